;; Packing three objects into a box (paper Fig. 2(a), section V-A).
;;
;; item_1, item_2 and item_3 start on the table; each has one goal pose in its own slot of the
;; box. No order is imposed here: the planner chooses it, and the geometric check of every
;; (pack ...) action may later add learned facts (see the domain file) that rule orders out.
;; Every item starts with (waiting ?x c0): no unmet conditions.
(define (problem pack-three-objects)
  (:domain packing)
  (:objects
    item_1 item_2 item_3 - item
    slot_1 slot_2 slot_3 - slot)
  (:init
    (at-start item_1) (at-start item_2) (at-start item_3)
    (goal-slot item_1 slot_1) (goal-slot item_2 slot_2) (goal-slot item_3 slot_3)
    (slot-free slot_1) (slot-free slot_2) (slot-free slot_3)
    (waiting item_1 c0) (waiting item_2 c0) (waiting item_3 c0))
  (:goal (and
    (packed item_1 slot_1)
    (packed item_2 slot_2)
    (packed item_3 slot_3)))
)

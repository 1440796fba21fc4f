;; Packing three objects into a box (domains/packing/problem.pddl, written plainly: no
;; (at-start ...) or (waiting ... c0) facts, the compiler adds them for every item).
(define (problem pack-three-objects)
  (:domain packing-plain)
  (:objects
    item_1 item_2 item_3 - item
    slot_1 slot_2 slot_3 - slot)
  (:init
    (goal-slot item_1 slot_1) (goal-slot item_2 slot_2) (goal-slot item_3 slot_3)
    (slot-free slot_1) (slot-free slot_2) (slot-free slot_3))
  (:goal (and
    (packed item_1 slot_1)
    (packed item_2 slot_2)
    (packed item_3 slot_3)))
)

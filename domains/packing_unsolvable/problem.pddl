;; Packing three objects when one goal slot is out of reach: an unsolvable task.
;;
;; The same three items and slots as domains/packing/problem.pddl, but in scene.toml slot_3
;; (item_3's goal) is in a second box 1.1 m in front of the robot, beyond the Panda's reach.
;; No grasp survives at that goal whatever else is placed, so the geometric check of
;; (pack item_3 slot_3) fails with no blocker; the attachment loop learns that the action is
;; infeasible in every context, the task planner then finds no plan, and the loop stops with
;; a report instead of trying more orders.
;;
;; The domain is the packing domain (same text as domains/packing/domain.pddl).
(define (problem pack-three-objects-one-unreachable)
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

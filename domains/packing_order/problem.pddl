;; Packing three interlocking puzzle blocks into a tight box: the order matters.
;;
;; puzzle_l (an L-shaped block), puzzle_t (a T) and puzzle_z (a Z) fill the box together, each
;; in its own slot (geometry in scene.toml). puzzle_t lies flat in the middle slot and can only
;; be grasped by fingers reaching down beside it; puzzle_z, standing on end in the next slot
;; 15 mm away, leaves no room for a finger once it is there -- every grasp of puzzle_t at its
;; goal then collides with puzzle_z. puzzle_t must therefore go into the box BEFORE puzzle_z.
;; Nothing in this file says
;; so: when the planner first proposes puzzle_z before puzzle_t, the geometric check of
;; (pack puzzle_t slot_2) fails with puzzle_z as the blocker, the attachment loop learns
;; (after puzzle_z puzzle_t) ("puzzle_z only after puzzle_t") and replans.
;;
;; The domain is the packing domain (same text as domains/packing/domain.pddl).
(define (problem pack-puzzle-blocks)
  (:domain packing)
  (:objects
    puzzle_l puzzle_t puzzle_z - item
    slot_1 slot_2 slot_3 - slot)
  (:init
    (at-start puzzle_l) (at-start puzzle_t) (at-start puzzle_z)
    (goal-slot puzzle_l slot_1) (goal-slot puzzle_t slot_2) (goal-slot puzzle_z slot_3)
    (slot-free slot_1) (slot-free slot_2) (slot-free slot_3)
    (waiting puzzle_l c0) (waiting puzzle_t c0) (waiting puzzle_z c0))
  (:goal (and
    (packed puzzle_l slot_1)
    (packed puzzle_t slot_2)
    (packed puzzle_z slot_3)))
)

;; Packing, written plainly: the domain of domains/packing without its learning interface.
;;
;; This is what a user writes for a task of their own: their predicates and their actions,
;; nothing else. geometry.toml beside it declares which actions are geometric (here the one
;; action, pack, moves its ?o to that object's goal in scene.toml); the compiler
;; (tamp/compile.py) adds the bookkeeping that learning needs (at-start, placed, waiting ... c0,
;; the nogood predicates and the satisfy/defer/release/unblock actions). Compiled, this task is
;; domains/packing fact for fact, and it is solved with the same plan (docs/own_task.md).
;;   tamp solve domains/packing_plain
(define (domain packing-plain)
  (:requirements :strips :typing)
  (:types item slot)
  (:predicates
    (goal-slot ?o - item ?s - slot)   ; static: the slot whose goal pose item ?o must reach
    (slot-free ?s - slot)             ; nothing has been packed into slot ?s yet
    (packed ?o - item ?s - slot))     ; item ?o is at its goal pose in slot ?s

  (:action pack
    :parameters (?o - item ?s - slot)
    :precondition (and (goal-slot ?o ?s) (slot-free ?s))
    :effect (and (not (slot-free ?s)) (packed ?o ?s))))

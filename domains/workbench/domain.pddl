;; Workbench: a domain of one's own, written plainly (docs/own_task.md walks through it).
;;
;; Clear a part off the bench onto the shelf, then take the drill to its work. Nothing here
;; is bookkeeping: geometry.toml declares the two geometric actions (store moves its ?p and
;; releases it at its goal; use-tool moves its ?t and keeps it in the hand at its goal), and
;; the compiler (tamp/compile.py) adds the learning interface. The moved objects have two
;; types, part and tool, so they share a supertype (thing): the interface is typed on it.
;;   tamp solve domains/workbench
(define (domain workbench)
  (:requirements :strips :typing)
  (:types part tool - thing
          spot)
  (:predicates
    (spot-free ?s - spot)            ; nothing stored on spot ?s yet
    (stored ?p - part ?s - spot)     ; part ?p is at its goal pose, on spot ?s
    (bench-clear)                    ; a part has been cleared away
    (at-work ?t - tool))             ; tool ?t is held at its working pose

  ;; the moved object need not be the first parameter: geometry.toml names it
  (:action store
    :parameters (?s - spot ?p - part)
    :precondition (spot-free ?s)
    :effect (and (not (spot-free ?s)) (stored ?p ?s) (bench-clear)))

  (:action use-tool
    :parameters (?t - tool)
    :precondition (bench-clear)
    :effect (at-work ?t)))

;; Handover: bring a part from where one arm reaches to where only the other arm reaches.
;;
;; A plain domain (geometry.toml declares the geometric action). The scene has two arms
;; ([[robots]] in scene.toml) too far apart for either to reach both the start and the goal;
;; the mid-level planner chooses the arms and hands the part over in the air between them.
;;   tamp solve domains/handover
(define (domain handover)
  (:requirements :strips :typing)
  (:types part station)
  (:predicates
    (free ?s - station)              ; nothing delivered to station ?s yet
    (delivered ?p - part ?s - station))

  (:action deliver
    :parameters (?p - part ?s - station)
    :precondition (free ?s)
    :effect (and (not (free ?s)) (delivered ?p ?s))))

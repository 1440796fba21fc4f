;; Deliver the L block to the right arm's station (scene.toml gives its geometry).
(define (problem hand-it-over)
  (:domain handover)
  (:objects
    puzzle_l - part
    right_station - station)
  (:init (free right_station))
  (:goal (delivered puzzle_l right_station)))

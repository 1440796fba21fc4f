;; Store the L block on the shelf, then hold the drill at the nut (scene.toml gives both
;; their geometry: the PDDL names block and drill are the scene's object names).
(define (problem clear-then-drill)
  (:domain workbench)
  (:objects
    block - part
    drill - tool
    shelf - spot)
  (:init (spot-free shelf))
  (:goal (and (stored block shelf) (at-work drill))))

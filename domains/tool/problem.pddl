;; Using a tool (paper Fig. 2(c), section V-C): move the drill from its start pose on the table
;; to its working pose on the nut. The regrasp sequence that reorients it is the mid-level's
;; work; symbolically this is a single (move-to-work drill).
(define (problem drill-to-nut)
  (:domain tool)
  (:objects drill - tool)
  (:init (at-start drill) (waiting drill c0))
  (:goal (at-work drill))
)

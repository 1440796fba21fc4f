;; Assembling three interlocking blocks (paper Fig. 2(b), section V-B).
;;
;; block_base lies on the fixture; block_middle rests on block_base; block_top interlocks with
;; both: it slides down between block_base and block_middle. Hence the structural precedences
;;   (after block_middle block_base)
;;   (after block_top block_base) (after block_top block_middle)
;; and the matching (waiting ?p cN) counts: block_base c0, block_middle c1, block_top c2.
;; The only order the structure allows is base, middle, top.
(define (problem assemble-three-blocks)
  (:domain assembly)
  (:objects
    block_base block_middle block_top - part
    c1 c2 - count)
  (:init
    (next c0 c1) (next c1 c2)
    (at-start block_base) (at-start block_middle) (at-start block_top)
    (after block_middle block_base)
    (after block_top block_base)
    (after block_top block_middle)
    (waiting block_base c0) (waiting block_middle c1) (waiting block_top c2))
  (:goal (and
    (assembled block_base)
    (assembled block_middle)
    (assembled block_top)))
)

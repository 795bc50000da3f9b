; i1 can only be paired with i2 (itself and the spare are excluded), so i2 ends up paired too.
(define (problem pair-one)
  (:domain pairs)
  (:objects i1 i2 - item)
  (:init (single i1) (single i2) (single spare))
  (:goal (and (paired i1) (mirrored spare spare))))

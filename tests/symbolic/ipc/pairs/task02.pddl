; Unsolvable: pairing i1 uses up i2, the only other item that may be its partner.
(define (problem pair-unsolvable)
  (:domain pairs)
  (:objects i1 i2 - item)
  (:init (single i1) (single i2) (single spare))
  (:goal (and (paired i1) (single i2))))

; (mirrored i1 i2) needs (= i1 i2): no operator can achieve it.
(define (problem mirror-two)
  (:domain pairs)
  (:objects i1 i2 - item)
  (:init (single i1) (single i2))
  (:goal (mirrored i1 i2)))

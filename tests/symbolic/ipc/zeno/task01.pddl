; fly a c2 c1, board p1 a c1, fly a c1 c3, debark p1 a c3
(define (problem fetch)
  (:domain zeno)
  (:objects p1 - person a - plane c1 c2 c3 - city)
  (:init (at p1 c1) (at a c2))
  (:goal (at p1 c3)))

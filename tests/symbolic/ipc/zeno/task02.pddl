; fly a c1 c2, board p2, fly a c2 c3, debark p2, and p1 stays: 4
(define (problem two-people)
  (:domain zeno)
  (:objects p1 p2 - person a - plane c1 c2 c3 - city)
  (:init (at p1 c1) (at p2 c2) (at a c1))
  (:goal (and (at p1 c1) (at p2 c3))))

; Six cities on a line; t1 drives from c1 to c6 (5 steps). t2 and visited are irrelevant.
(define (problem line)
  (:domain roads)
  (:objects t1 t2 - truck c1 c2 c3 c4 c5 c6 - city)
  (:init (at t1 c1) (at t2 c3) (road c1 c2) (road c2 c1) (road c2 c3) (road c3 c2) (road c3 c4) (road c4 c3) (road c4 c5) (road c5 c4) (road c5 c6) (road c6 c5))
  (:goal (at t1 c6)))

; unlock s1, turn-on s1, turn-off s2, turn-off s3, lock s3
(define (problem three-switches)
  (:domain switches)
  (:objects s1 s2 s3 - switch)
  (:init (locked s1) (on s2) (on s3))
  (:goal (and (on s1) (not (on s2)) (locked s3))))

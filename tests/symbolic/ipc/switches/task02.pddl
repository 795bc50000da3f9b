; A negative goal alone: turn-off s1 (and nothing for s2, already off).
(define (problem all-off)
  (:domain switches)
  (:objects s1 s2 - switch)
  (:init (on s1) (locked s2))
  (:goal (and (not (on s1)) (not (on s2)))))

; Goal (test_swapped): the mapping swapped, peg1 into hole2 and peg2 into hole1 (paper Table I).
; :init is a placeholder; the environment parses the real initial state.
(define (problem peg_in_hole_test_swapped)
  (:domain peg_in_hole)
  (:objects peg1 peg2 - peg
            hole1 hole2 - hole)
  (:init (HandEmpty) (OnTable peg1) (OnTable peg2) (IsClear hole1) (IsClear hole2))
  (:goal (and (In peg1 hole2) (In peg2 hole1))))

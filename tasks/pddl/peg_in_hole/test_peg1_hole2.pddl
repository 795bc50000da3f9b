; Goal (test_peg1_hole2): only peg1 into hole2 (peg2 stays where it is) (paper Table I).
; :init is a placeholder; the environment parses the real initial state.
(define (problem peg_in_hole_test_peg1_hole2)
  (:domain peg_in_hole)
  (:objects peg1 peg2 - peg
            hole1 hole2 - hole)
  (:init (HandEmpty) (OnTable peg1) (OnTable peg2) (IsClear hole1) (IsClear hole2))
  (:goal (and (In peg1 hole2))))

; Goal (train): peg1 into hole1 and peg2 into hole2 (paper Table I).
; :init is a placeholder; the environment parses the real initial state.
(define (problem peg_in_hole_train)
  (:domain peg_in_hole)
  (:objects peg1 peg2 - peg
            hole1 hole2 - hole)
  (:init (HandEmpty) (OnTable peg1) (OnTable peg2) (IsClear hole1) (IsClear hole2))
  (:goal (and (In peg1 hole1) (In peg2 hole2))))

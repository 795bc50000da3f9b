; Test goal (paper Table I): hammer1 into cabinet0, and cabinet1 left open (hammer0 stays out).
; :init is a placeholder; the environment parses the real initial state.
(define (problem stow_hammer_test_hammer1_cabinet0_open)
  (:domain stow_hammer)
  (:objects hammer0 hammer1 - hammer
            cabinet0 cabinet1 - cabinet)
  (:init (HandEmpty) (AllClosed) (Resting hammer0) (Resting hammer1)
         (Closed cabinet0) (Closed cabinet1))
  (:goal (and (InCabinet hammer1 cabinet0) (Closed cabinet0) (Open cabinet1))))

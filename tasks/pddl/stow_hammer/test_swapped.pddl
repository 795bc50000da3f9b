; Test goal (paper Table I): the hammer-cabinet mapping swapped, both cabinets closed.
; :init is a placeholder; the environment parses the real initial state.
(define (problem stow_hammer_test_swapped)
  (:domain stow_hammer)
  (:objects hammer0 hammer1 - hammer
            cabinet0 cabinet1 - cabinet)
  (:init (HandEmpty) (AllClosed) (Resting hammer0) (Resting hammer1)
         (Closed cabinet0) (Closed cabinet1))
  (:goal (and (InCabinet hammer0 cabinet1) (InCabinet hammer1 cabinet0)
              (Closed cabinet0) (Closed cabinet1))))

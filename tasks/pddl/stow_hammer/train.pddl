; Training goal (paper Table I): each hammer in its own cabinet, both cabinets closed.
; :init is a placeholder; the environment parses the real initial state.
(define (problem stow_hammer_train)
  (:domain stow_hammer)
  (:objects hammer0 hammer1 - hammer
            cabinet0 cabinet1 - cabinet)
  (:init (HandEmpty) (AllClosed) (Resting hammer0) (Resting hammer1)
         (Closed cabinet0) (Closed cabinet1))
  (:goal (and (InCabinet hammer0 cabinet0) (InCabinet hammer1 cabinet1)
              (Closed cabinet0) (Closed cabinet1))))

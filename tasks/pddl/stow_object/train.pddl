; Training goal (as in StowHammer): each item in its own cabinet, both cabinets closed.
; :init is a placeholder; the environment parses the real initial state.
(define (problem stow_object_train)
  (:domain stow_object)
  (:objects item0 item1 - item
            cabinet0 cabinet1 - cabinet)
  (:init (HandEmpty) (AllClosed) (Resting item0) (Resting item1)
         (Closed cabinet0) (Closed cabinet1))
  (:goal (and (InCabinet item0 cabinet0) (InCabinet item1 cabinet1)
              (Closed cabinet0) (Closed cabinet1))))

; Test goal (as in StowHammer): the item-cabinet mapping swapped, both cabinets closed.
; :init is a placeholder; the environment parses the real initial state.
(define (problem stow_object_test_swapped)
  (:domain stow_object)
  (:objects item0 item1 - item
            cabinet0 cabinet1 - cabinet)
  (:init (HandEmpty) (AllClosed) (Resting item0) (Resting item1)
         (Closed cabinet0) (Closed cabinet1))
  (:goal (and (InCabinet item0 cabinet1) (InCabinet item1 cabinet0)
              (Closed cabinet0) (Closed cabinet1))))

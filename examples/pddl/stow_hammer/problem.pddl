; Training goal of StowHammer: each hammer in its own cabinet, both cabinets closed.
; Optimal plan (8 steps): Pull, Pick, Place, Push for one cabinet, then the same for the other.
(define (problem stow_two_hammers)
  (:domain stow_hammer)
  (:objects
    hammer0 hammer1 - hammer
    cabinet0 cabinet1 - cabinet
  )
  (:init
    (HandEmpty)
    (AllClosed)
    (OnTable hammer0)
    (OnTable hammer1)
    (Closed cabinet0)
    (Closed cabinet1)
  )
  (:goal (and
    (InCabinet hammer0 cabinet0)
    (InCabinet hammer1 cabinet1)
    (Closed cabinet0)
    (Closed cabinet1)
  ))
)

; StowHammer (LEAGUE, Cheng & Xu RA-L 2023, Sec. V): stow hammers into cabinet drawers.
; The workspace is tight, so only one drawer may be open at a time: AllClosed() holds exactly
; when no drawer is open, Pull (open) needs it and Push (close) restores it. Pull and Push need
; the gripper free, so a drawer is opened before its hammer is picked.
(define (domain stow_hammer)
  (:requirements :strips :typing)
  (:types
    hammer - object
    cabinet - object
  )
  (:predicates
    (HandEmpty)
    (AllClosed)
    (Holding ?h - hammer)
    (OnTable ?h - hammer)
    (InCabinet ?h - hammer ?c - cabinet)
    (Open ?c - cabinet)
    (Closed ?c - cabinet)
  )
  (:action Pick
    :parameters (?h - hammer)
    :precondition (and (HandEmpty) (OnTable ?h))
    :effect (and (Holding ?h) (not (HandEmpty)) (not (OnTable ?h)))
  )
  (:action Place
    :parameters (?h - hammer ?c - cabinet)
    :precondition (and (Holding ?h) (Open ?c))
    :effect (and (HandEmpty) (InCabinet ?h ?c) (not (Holding ?h)))
  )
  (:action Pull
    :parameters (?c - cabinet)
    :precondition (and (HandEmpty) (Closed ?c) (AllClosed))
    :effect (and (Open ?c) (not (Closed ?c)) (not (AllClosed)))
  )
  (:action Push
    :parameters (?c - cabinet)
    :precondition (and (HandEmpty) (Open ?c))
    :effect (and (Closed ?c) (AllClosed) (not (Open ?c)))
  )
)

; StowObject (LEAGUE, Sec. IV-E, real-robot variant): stow two objects into the two cabinets.
; The StowHammer operators unchanged (tests/tasks/test_real_variants.py compares them), only
; the graspable subtype differs: items instead of hammers.
(define (domain stow_object)
  (:requirements :strips :typing)
  (:types graspable cabinet - object
          item - graspable)
  (:predicates
    (HandEmpty)
    (AllClosed)
    (DrawerOpen)
    (Holding ?o - graspable)
    (Resting ?o - graspable)
    (InCabinet ?o - graspable ?c - cabinet)
    (Open ?c - cabinet)
    (Closed ?c - cabinet))

  (:action Pick
    :parameters (?o - graspable)
    :precondition (and (HandEmpty) (Resting ?o) (DrawerOpen))
    :effect (and (Holding ?o)
                 (not (HandEmpty)) (not (Resting ?o))))

  (:action Place
    :parameters (?o - graspable ?c - cabinet)
    :precondition (and (Holding ?o) (Open ?c))
    :effect (and (HandEmpty) (InCabinet ?o ?c) (Resting ?o)
                 (not (Holding ?o))))

  (:action Pull
    :parameters (?c - cabinet)
    :precondition (and (HandEmpty) (Closed ?c) (AllClosed))
    :effect (and (Open ?c) (DrawerOpen)
                 (not (Closed ?c)) (not (AllClosed))))

  (:action Push
    :parameters (?c - cabinet)
    :precondition (and (HandEmpty) (Open ?c))
    :effect (and (Closed ?c) (AllClosed)
                 (not (Open ?c)) (not (DrawerOpen)))))

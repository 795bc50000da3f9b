; StowHammer (LEAGUE, Sec. IV-A): stow two hammers into the drawers of two cabinets.
; The workspace is tight: the two drawers open into one narrow aisle, so while one is open the
; other cannot open. AllClosed and its complement DrawerOpen say which; Pull needs AllClosed.
; Pick, Pull and Push are the drawer-task skill contract (docs/skill_contract.md): the same
; blocks, character for character, appear in make_coffee and stow_object. Pick needs a drawer
; open because in MakeCoffee the object comes out of a drawer; here it means "have a drawer
; ready before taking a hammer" (Pull needs the hand empty, and there is no Place on the table).
(define (domain stow_hammer)
  (:requirements :strips :typing)
  (:types graspable cabinet - object
          hammer - graspable)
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

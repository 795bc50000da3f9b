; MakeCoffee (LEAGUE, Sec. IV-A, IV-D): take a coffee pod out of a closed cabinet drawer, insert
; it into the holder of a coffee machine, and close both the machine's lid and the cabinet.
; Pick, Pull and Push are the drawer-task skill contract (docs/skill_contract.md): the same
; blocks as in stow_hammer, so skills trained there load and run here. Pick needs DrawerOpen:
; with one cabinet, that is exactly "the drawer the pod lies in is open".
(define (domain make_coffee)
  (:requirements :strips :typing)
  (:types graspable cabinet machine - object
          pod - graspable)
  (:predicates
    (HandEmpty)
    (AllClosed)
    (DrawerOpen)
    (Holding ?o - graspable)
    (Resting ?o - graspable)
    (Open ?c - cabinet)
    (Closed ?c - cabinet)
    (InHolder ?o - pod ?m - machine)
    (LidOpen ?m - machine)
    (LidClosed ?m - machine))

  (:action Pick
    :parameters (?o - graspable)
    :precondition (and (HandEmpty) (Resting ?o) (DrawerOpen))
    :effect (and (Holding ?o)
                 (not (HandEmpty)) (not (Resting ?o))))

  (:action Pull
    :parameters (?c - cabinet)
    :precondition (and (HandEmpty) (Closed ?c) (AllClosed))
    :effect (and (Open ?c) (DrawerOpen)
                 (not (Closed ?c)) (not (AllClosed))))

  (:action Push
    :parameters (?c - cabinet)
    :precondition (and (HandEmpty) (Open ?c))
    :effect (and (Closed ?c) (AllClosed)
                 (not (Open ?c)) (not (DrawerOpen))))

  (:action InsertHolder
    :parameters (?o - pod ?m - machine)
    :precondition (and (Holding ?o) (LidOpen ?m))
    :effect (and (HandEmpty) (InHolder ?o ?m)
                 (not (Holding ?o))))

  (:action CloseLid
    :parameters (?m - machine)
    :precondition (and (HandEmpty) (LidOpen ?m))
    :effect (and (LidClosed ?m)
                 (not (LidOpen ?m)))))

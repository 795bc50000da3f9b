; StackThreeAtTarget (LEAGUE, Sec. IV-E, real-robot variant): three cubes stacked at the target.
; The StackAtTarget domain unchanged (tests/tasks/test_real_variants.py checks it block for block),
; so StackAtTarget's Pick and Place skills run here as they are.
; (not (= ?c ?s)): a cube never rests on or comes off itself. PDDL lets two parameters bind one
; object unless the domain says otherwise, and a cube is a support.
(define (domain stack_at_target)
  (:requirements :strips :typing :equality)
  (:types support - object
          cube target table - support)
  (:predicates
    (HandEmpty)
    (Holding ?c - cube)
    (On ?c - cube ?s - support)
    (Clear ?s - support))

  (:action Pick
    :parameters (?c - cube ?s - support)
    :precondition (and (HandEmpty) (On ?c ?s) (Clear ?c) (not (= ?c ?s)))
    :effect (and (Holding ?c) (Clear ?s)
                 (not (HandEmpty)) (not (On ?c ?s))))

  (:action Place
    :parameters (?c - cube ?s - support)
    :precondition (and (Holding ?c) (Clear ?s) (not (= ?c ?s)))
    :effect (and (HandEmpty) (On ?c ?s)
                 (not (Holding ?c)) (not (Clear ?s)))))

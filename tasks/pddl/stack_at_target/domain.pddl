; StackAtTarget (LEAGUE, Sec. IV-A): stack two cubes on a tight target region in a given order.
; One Place serves every support: cubes, the target region and the table are all `support`s.
; Clear(?s) reads "?s can take one more cube": nothing rests on a cube or on the target; for the
; table it holds while some cube is off the table (see tasks/stack_at_target.py for why).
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

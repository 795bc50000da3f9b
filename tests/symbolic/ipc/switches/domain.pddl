; :negative-preconditions. A switch turns on only while off and unlocked, locks only while off.
(define (domain switches)
  (:requirements :strips :typing :negative-preconditions)
  (:types switch)
  (:predicates (on ?s - switch) (locked ?s - switch))
  (:action turn-on
    :parameters (?s - switch)
    :precondition (and (not (on ?s)) (not (locked ?s)))
    :effect (on ?s))
  (:action turn-off
    :parameters (?s - switch)
    :precondition (on ?s)
    :effect (not (on ?s)))
  (:action lock
    :parameters (?s - switch)
    :precondition (not (on ?s))
    :effect (locked ?s))
  (:action unlock
    :parameters (?s - switch)
    :precondition (locked ?s)
    :effect (not (locked ?s))))

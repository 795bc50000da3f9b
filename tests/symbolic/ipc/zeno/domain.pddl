; (either ...) types: people and planes are both "at" a city.
(define (domain zeno)
  (:requirements :strips :typing :equality)
  (:types person plane city)
  (:predicates (at ?x - (either person plane) ?c - city) (in ?p - person ?a - plane))
  (:action board
    :parameters (?p - person ?a - plane ?c - city)
    :precondition (and (at ?p ?c) (at ?a ?c))
    :effect (and (in ?p ?a) (not (at ?p ?c))))
  (:action debark
    :parameters (?p - person ?a - plane ?c - city)
    :precondition (and (in ?p ?a) (at ?a ?c))
    :effect (and (at ?p ?c) (not (in ?p ?a))))
  (:action fly
    :parameters (?a - plane ?from ?to - city)
    :precondition (and (at ?a ?from) (not (= ?from ?to)))
    :effect (and (at ?a ?to) (not (at ?a ?from)))))

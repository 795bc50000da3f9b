; Static facts: road is never changed, so only drives along roads are instantiated.
(define (domain roads)
  (:requirements :strips :typing)
  (:types truck city)
  (:predicates (road ?a ?b - city) (at ?t - truck ?c - city) (visited ?c - city))
  (:action drive
    :parameters (?t - truck ?from ?to - city)
    :precondition (and (at ?t ?from) (road ?from ?to))
    :effect (and (at ?t ?to) (visited ?to) (not (at ?t ?from)))))

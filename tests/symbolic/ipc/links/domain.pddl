; Bindings may repeat objects: (link ?a ?b) also links a node to itself (PDDL semantics).
(define (domain links)
  (:requirements :strips :typing)
  (:types node)
  (:predicates (free ?n - node) (linked ?a ?b - node) (tagged ?n - node))
  (:action link
    :parameters (?a ?b - node)
    :precondition (and (free ?a) (free ?b))
    :effect (linked ?a ?b))
  (:action tag
    :parameters (?n - node)
    :precondition (linked ?n ?n)
    :effect (tagged ?n)))

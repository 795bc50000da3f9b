; Constants in action bodies: one hammer, named in the domain, fixes every part.
(define (domain workshop)
  (:requirements :strips :typing)
  (:types tool part)
  (:constants hammer - tool bench - part)
  (:predicates (on-bench ?t - tool) (holding ?t - tool) (fixed ?p - part))
  (:action take-hammer
    :parameters ()
    :precondition (on-bench hammer)
    :effect (and (holding hammer) (not (on-bench hammer))))
  (:action put-back
    :parameters (?t - tool)
    :precondition (holding ?t)
    :effect (and (on-bench ?t) (not (holding ?t))))
  (:action fix
    :parameters (?p - part)
    :precondition (and (holding hammer) (fixed bench))
    :effect (fixed ?p))
  (:action fix-bench
    :parameters ()
    :precondition (holding hammer)
    :effect (fixed bench)))

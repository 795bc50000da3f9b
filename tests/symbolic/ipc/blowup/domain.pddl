; Six free parameters over twelve objects: about three million bindings, far too many to ground.
(define (domain blowup)
  (:requirements :strips)
  (:constants o1 o2 o3 o4 o5 o6)
  (:predicates (done) (mark ?a ?b ?c ?d ?e ?f))
  (:action mark-all
    :parameters (?a ?b ?c ?d ?e ?f)
    :precondition ()
    :effect (mark ?a ?b ?c ?d ?e ?f))
  (:action finish
    :parameters ()
    :precondition (mark o1 o2 o3 o4 o5 o6)
    :effect (done)))

; :equality. pair needs two different items; mirror needs one item twice; the spare can't be paired.
(define (domain pairs)
  (:requirements :strips :typing :equality)
  (:types item)
  (:constants spare - item)
  (:predicates (single ?i - item) (paired ?i - item) (mirrored ?a ?b - item))
  (:action pair
    :parameters (?a ?b - item)
    :precondition (and (single ?a) (single ?b) (not (= ?a ?b))
                       (not (= ?a spare)) (not (= ?b spare)))
    :effect (and (paired ?a) (paired ?b) (not (single ?a)) (not (single ?b))))
  (:action mirror
    :parameters (?a ?b - item)
    :precondition (and (single ?a) (= ?a ?b))
    :effect (mirrored ?a ?b)))

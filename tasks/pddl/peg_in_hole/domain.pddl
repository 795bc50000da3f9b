; PegInHole (LEAGUE, Sec. III-A running example and Sec. IV-A): pick up pegs and insert them
; into the horizontal side holes of a fixed block.
(define (domain peg_in_hole)
  (:requirements :strips :typing)
  (:types peg hole - object)
  (:predicates
    (HandEmpty)
    (OnTable ?p - peg)
    (Holding ?p - peg)
    (IsClear ?h - hole)
    (In ?p - peg ?h - hole))

  (:action Pick
    :parameters (?p - peg)
    :precondition (and (HandEmpty) (OnTable ?p))
    :effect (and (Holding ?p)
                 (not (HandEmpty)) (not (OnTable ?p))))

  (:action Insert
    :parameters (?p - peg ?h - hole)
    :precondition (and (Holding ?p) (IsClear ?h))
    :effect (and (HandEmpty) (In ?p ?h)
                 (not (Holding ?p)) (not (IsClear ?h)))))

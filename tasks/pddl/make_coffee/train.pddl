; The MakeCoffee goal (paper Sec. IV-A): pod in the holder, lid closed, cabinet closed.
; :init is a placeholder; the environment parses the real initial state.
(define (problem make_coffee_train)
  (:domain make_coffee)
  (:objects pod - pod
            cabinet - cabinet
            machine - machine)
  (:init (HandEmpty) (AllClosed) (Resting pod) (Closed cabinet) (LidOpen machine))
  (:goal (and (InHolder pod machine) (LidClosed machine) (Closed cabinet))))

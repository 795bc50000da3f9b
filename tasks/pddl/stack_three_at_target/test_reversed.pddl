; Test goal: the order reversed, cube3 at the target, then cube2, then cube1 on top.
; :init is a placeholder; the environment parses the real initial state.
(define (problem stack_three_at_target_test_reversed)
  (:domain stack_at_target)
  (:objects cube1 cube2 cube3 - cube
            target - target
            table - table)
  (:init (HandEmpty) (On cube1 table) (On cube2 table) (On cube3 table)
         (Clear cube1) (Clear cube2) (Clear cube3) (Clear target))
  (:goal (and (On cube3 target) (On cube2 cube3) (On cube1 cube2))))

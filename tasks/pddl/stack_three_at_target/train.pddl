; Training goal: cube1 on the target region, cube2 on cube1, cube3 on cube2.
; :init is a placeholder; the environment parses the real initial state.
(define (problem stack_three_at_target_train)
  (:domain stack_at_target)
  (:objects cube1 cube2 cube3 - cube
            target - target
            table - table)
  (:init (HandEmpty) (On cube1 table) (On cube2 table) (On cube3 table)
         (Clear cube1) (Clear cube2) (Clear cube3) (Clear target))
  (:goal (and (On cube1 target) (On cube2 cube1) (On cube3 cube2))))

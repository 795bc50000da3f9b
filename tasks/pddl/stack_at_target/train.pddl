; Training goal: cube1 (red) on the target region, cube2 (blue) on cube1.
; :init is a placeholder; the environment parses the real initial state.
(define (problem stack_at_target_train)
  (:domain stack_at_target)
  (:objects cube1 cube2 - cube
            target - target
            table - table)
  (:init (HandEmpty) (On cube1 table) (On cube2 table)
         (Clear cube1) (Clear cube2) (Clear target))
  (:goal (and (On cube1 target) (On cube2 cube1))))

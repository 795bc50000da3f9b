; Test goal: the order swapped, cube2 (blue) at the target and cube1 (red) on top of it.
(define (problem stack_at_target_test_swapped)
  (:domain stack_at_target)
  (:objects cube1 cube2 - cube
            target - target
            table - table)
  (:init (HandEmpty) (On cube1 table) (On cube2 table)
         (Clear cube1) (Clear cube2) (Clear target))
  (:goal (and (On cube2 target) (On cube1 cube2))))

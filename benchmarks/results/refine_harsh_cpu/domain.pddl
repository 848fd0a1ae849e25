(define (domain batchlfd-domain)
 (:requirements :strips :typing :negative-preconditions)
 (:types cube surface hand)
 (:constants
   gripper - hand
   table - surface
 )
 (:predicates 
             (is_interactable ?c - cube)
             (is_grasped ?c - cube)
             (is_reachable ?c - cube)
             (is_on_table ?c - cube ?s - surface)
             (is_above ?c - cube ?d - cube)
             (is_in_touch ?c - cube ?d - cube)
             (is_gripper_empty ?h - hand)
 )
 (:action pick
  :parameters ( ?x - cube)
  :precondition (and (not (is_grasped ?x)) (is_gripper_empty gripper) (is_interactable ?x) (is_on_table ?x table) (is_reachable ?x))
  :effect (and (not (is_gripper_empty gripper)) (not (is_on_table ?x table)) (is_grasped ?x)))
 (:action pick_2
  :parameters ( ?x - cube ?y - cube ?z - cube)
  :precondition (and (not (is_above ?x ?y)) (not (is_above ?x ?z)) (not (is_above ?y ?x)) (not (is_above ?z ?x)) (not (is_above ?z ?y)) (not (is_grasped ?x)) (not (is_grasped ?y)) (not (is_grasped ?z)) (is_gripper_empty gripper) (is_in_touch ?x ?y) (is_in_touch ?x ?z) (is_in_touch ?y ?x) (is_in_touch ?z ?x) (is_interactable ?x) (is_interactable ?y) (not (is_on_table ?x table)) (is_on_table ?z table) (is_reachable ?x) (is_reachable ?y) (is_reachable ?z))
  :effect (and (not (is_gripper_empty gripper)) (not (is_in_touch ?x ?y)) (not (is_in_touch ?x ?z)) (not (is_in_touch ?y ?x)) (not (is_in_touch ?z ?x)) (is_grasped ?x)))
 (:action pick_3
  :parameters ( ?x - cube ?y - cube)
  :precondition (and (not (is_above ?x ?y)) (not (is_above ?y ?x)) (not (is_grasped ?x)) (not (is_grasped ?y)) (is_gripper_empty gripper) (is_in_touch ?x ?y) (is_in_touch ?y ?x) (is_interactable ?x) (is_interactable ?y) (is_on_table ?x table) (is_on_table ?y table) (is_reachable ?x) (is_reachable ?y))
  :effect (and (not (is_gripper_empty gripper)) (not (is_in_touch ?x ?y)) (not (is_in_touch ?y ?x)) (not (is_on_table ?x table)) (is_grasped ?x)))
 (:action pick_4
  :parameters ( ?x - cube ?y - cube ?z - cube)
  :precondition (and (not (is_above ?x ?y)) (not (is_above ?x ?z)) (not (is_above ?y ?x)) (not (is_above ?z ?x)) (not (is_grasped ?x)) (not (is_grasped ?y)) (not (is_grasped ?z)) (is_gripper_empty gripper) (is_in_touch ?x ?y) (is_in_touch ?x ?z) (is_in_touch ?y ?x) (is_in_touch ?z ?x) (is_interactable ?x) (is_on_table ?x table) (is_reachable ?x) (is_reachable ?y) (is_reachable ?z))
  :effect (and (not (is_gripper_empty gripper)) (not (is_in_touch ?x ?y)) (not (is_in_touch ?x ?z)) (not (is_in_touch ?y ?x)) (not (is_in_touch ?z ?x)) (not (is_on_table ?x table)) (is_grasped ?x)))
 (:action pick_6
  :parameters ( ?x - cube ?y - cube ?z - cube)
  :precondition (and (is_above ?x ?y) (not (is_above ?x ?z)) (not (is_above ?y ?x)) (not (is_above ?y ?z)) (not (is_above ?z ?x)) (not (is_above ?z ?y)) (not (is_grasped ?x)) (not (is_grasped ?y)) (not (is_grasped ?z)) (is_gripper_empty gripper) (is_in_touch ?x ?y) (is_in_touch ?x ?z) (is_in_touch ?y ?x) (is_in_touch ?y ?z) (is_in_touch ?z ?x) (is_in_touch ?z ?y) (is_interactable ?x) (not (is_interactable ?y)) (is_interactable ?z) (not (is_on_table ?x table)) (is_on_table ?y table) (is_on_table ?z table) (is_reachable ?x) (is_reachable ?y) (is_reachable ?z))
  :effect (and (not (is_above ?x ?y)) (not (is_gripper_empty gripper)) (not (is_in_touch ?x ?y)) (not (is_in_touch ?x ?z)) (not (is_in_touch ?y ?x)) (not (is_in_touch ?z ?x)) (is_grasped ?x) (is_interactable ?y)))
 (:action release
  :parameters ( ?x - cube)
  :precondition (and (is_grasped ?x) (not (is_gripper_empty gripper)) (is_interactable ?x) (not (is_on_table ?x table)) (is_reachable ?x))
  :effect (and (not (is_grasped ?x)) (is_gripper_empty gripper) (is_on_table ?x table)))
 (:action stack
  :parameters ( ?x - cube ?y - cube)
  :precondition (and (not (is_above ?x ?y)) (not (is_above ?y ?x)) (is_grasped ?x) (not (is_grasped ?y)) (not (is_gripper_empty gripper)) (not (is_in_touch ?x ?y)) (not (is_in_touch ?y ?x)) (is_interactable ?x) (is_interactable ?y) (is_reachable ?x) (is_reachable ?y))
  :effect (and (not (is_grasped ?x)) (not (is_interactable ?y)) (is_above ?x ?y) (is_gripper_empty gripper) (is_in_touch ?x ?y) (is_in_touch ?y ?x)))
 (:action unstack
  :parameters ( ?x - cube ?y - cube)
  :precondition (and (is_above ?x ?y) (not (is_above ?y ?x)) (not (is_grasped ?x)) (not (is_grasped ?y)) (is_gripper_empty gripper) (is_in_touch ?x ?y) (is_in_touch ?y ?x) (is_interactable ?x) (not (is_interactable ?y)) (is_reachable ?x) (is_reachable ?y))
  :effect (and (not (is_above ?x ?y)) (not (is_gripper_empty gripper)) (not (is_in_touch ?x ?y)) (not (is_in_touch ?y ?x)) (is_grasped ?x) (is_interactable ?y)))
)

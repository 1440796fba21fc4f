;; Packing: move every item from its start pose into its slot of a box.
;;
;; One action, (pack ?o ?s), takes item ?o from its start pose to its goal pose in slot ?s.
;; Everything geometric (grasping, regrasping through intermediate placements, the final
;; placing) happens inside that action in the mid-level tier; the symbolic planner only chooses
;; the ORDER in which the items go into the box. Items already in the box are obstacles for the
;; ones packed later, so the order decides which grasps remain.
;;
;; Requirements: plain STRIPS with typing (no negative preconditions, no quantifiers), so that
;; Fast Downward and pyperplan both read and solve it.
;;
;; Domain predicates
;;   (goal-slot ?o ?s)  static: the slot whose goal pose item ?o must reach
;;   (slot-free ?s)     nothing has been packed into slot ?s yet
;;   (packed ?o ?s)     item ?o is at its goal pose in slot ?s
;;
;; Learning interface (identical in every domain of this repository; the attachment loop in
;; tamp/attachment.py relies on these names):
;;   (at-start ?x)      ?x has not been moved yet (it is at its start pose)
;;   (placed ?x)        ?x is at its goal pose; a "geometric" action is one that adds
;;                      (placed ?p) for its first parameter ?p; nothing ever deletes it
;;   (after ?x ?y)      ?x may only be placed once ?y is placed
;;   (waiting ?x ?n)    ?x still has ?n unmet conditions (after-facts or open nogoods);
;;                      a geometric action needs (waiting ?p c0)
;;   (next ?n ?m)       static counter successor: ?m = ?n + 1 (c0 is a domain constant,
;;                      c1, c2, ... are problem objects)
;;   (nogood-for ?g ?o) learned nogood ?g: placing ?o fails while ALL blockers of ?g are
;;                      placed and ALL unmoved blockers of ?g are still at their starts
;;   (nogood-blocker ?g ?b)  ?b is one of the (placed) blockers of ?g
;;   (nogood-unmoved ?g ?u)  ?u is one of the unmoved blockers of ?g (in the way at its start)
;;   (nogood-open ?g)   ?g is not yet resolved
;;   (deferred ?g ?b)   ?g was resolved by making blocker ?b wait until ?g's object is placed
;;   (satisfy ?x ?y ...) bookkeeping: ?y is placed, so the condition (after ?x ?y) is met
;;   (defer ?g ?o ?b ...) bookkeeping: resolve nogood ?g of ?o by keeping its blocker ?b at
;;                      its start until ?o is placed ((deferred ?g ?b), ?b's count +1)
;;   (release ?g ?o ?b ...) bookkeeping: ?o is placed, so the deferred ?b may go (count -1)
;;   (unblock ?g ?o ?u ...) bookkeeping: resolve nogood ?g of ?o because its unmoved blocker
;;                      ?u has been placed, out of the way (?o's count -1)
;;
;; Learned knowledge is written into the PROBLEM only (this domain never changes). A failure
;; names the objects it depends on: blockers that were placed, and unmoved blockers that were
;; still at their starts; the attachment loop proves it with only those objects present.
;;   * one placed blocker b:  (after b o) and b's waiting count +1 -- exact, because
;;     placements are never undone;
;;   * one unmoved blocker u: (after o u) and o's waiting count +1 -- move u out of the way first;
;;   * several: a fresh nogood object g with (nogood-for g o), (nogood-blocker g b) for the
;;     placed blockers, (nogood-unmoved g u) for the unmoved ones, (nogood-open g), o's waiting
;;     count +1; the planner must (defer g o b) for a placed blocker b still at its start, or
;;     (unblock g o u) once an unmoved blocker u is placed -- exact;
;;   * no blocker (infeasible even with no other movable object present): a nogood that can
;;     never be resolved, so o can never be placed and a goal that needs o becomes unsolvable.
(define (domain packing)
  (:requirements :strips :typing)
  (:types item slot count nogood)
  (:constants c0 - count)
  (:predicates
    (goal-slot ?o - item ?s - slot)
    (slot-free ?s - slot)
    (packed ?o - item ?s - slot)
    (at-start ?x - item)
    (placed ?x - item)
    (after ?x - item ?y - item)
    (waiting ?x - item ?n - count)
    (next ?n - count ?m - count)
    (nogood-for ?g - nogood ?o - item)
    (nogood-blocker ?g - nogood ?b - item)
    (nogood-open ?g - nogood)
    (deferred ?g - nogood ?b - item)
    (nogood-unmoved ?g - nogood ?u - item))

  (:action pack
    :parameters (?o - item ?s - slot)
    :precondition (and (at-start ?o) (goal-slot ?o ?s) (slot-free ?s) (waiting ?o c0))
    :effect (and (not (at-start ?o)) (not (slot-free ?s)) (packed ?o ?s) (placed ?o)))

  (:action satisfy
    :parameters (?x - item ?y - item ?n - count ?m - count)
    :precondition (and (after ?x ?y) (placed ?y) (waiting ?x ?m) (next ?n ?m))
    :effect (and (not (after ?x ?y)) (not (waiting ?x ?m)) (waiting ?x ?n)))

  (:action defer
    :parameters (?g - nogood ?o - item ?b - item ?n - count ?m - count ?k - count ?l - count)
    :precondition (and (nogood-for ?g ?o) (nogood-blocker ?g ?b) (nogood-open ?g)
                       (at-start ?b) (waiting ?o ?m) (next ?n ?m) (waiting ?b ?k) (next ?k ?l))
    :effect (and (not (nogood-open ?g)) (deferred ?g ?b)
                 (not (waiting ?o ?m)) (waiting ?o ?n)
                 (not (waiting ?b ?k)) (waiting ?b ?l)))

  (:action release
    :parameters (?g - nogood ?o - item ?b - item ?n - count ?m - count)
    :precondition (and (deferred ?g ?b) (nogood-for ?g ?o) (placed ?o) (waiting ?b ?m) (next ?n ?m))
    :effect (and (not (deferred ?g ?b)) (not (waiting ?b ?m)) (waiting ?b ?n)))

  (:action unblock
    :parameters (?g - nogood ?o - item ?u - item ?n - count ?m - count)
    :precondition (and (nogood-for ?g ?o) (nogood-unmoved ?g ?u) (nogood-open ?g)
                       (placed ?u) (waiting ?o ?m) (next ?n ?m))
    :effect (and (not (nogood-open ?g)) (not (waiting ?o ?m)) (waiting ?o ?n)))
)

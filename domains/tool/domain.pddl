;; Using a tool: move the tool (a drill) from its start pose to its working pose.
;;
;; One action, (move-to-work ?t); the mid-level tier expands it into the key poses of the
;; regrasp sequence (grasp, pick up, intermediate placements, final pose), so no separate
;; grasp/release actions are modelled here.
;;
;; Requirements: plain STRIPS with typing (no negative preconditions, no quantifiers), so that
;; Fast Downward and pyperplan both read and solve it.
;;
;; Domain predicates
;;   (at-work ?t)       tool ?t is at its working pose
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
;;   (nogood-for ?g ?o) learned nogood ?g: placing ?o fails once ALL blockers of ?g are placed
;;   (nogood-blocker ?g ?b)  ?b is one of the blockers of ?g
;;   (nogood-open ?g)   ?g is not yet resolved
;;   (deferred ?g ?b)   ?g was resolved by making blocker ?b wait until ?g's object is placed
;;   (satisfy ?x ?y ...) bookkeeping: ?y is placed, so the condition (after ?x ?y) is met
;;   (defer ?g ?o ?b ...) bookkeeping: resolve nogood ?g of ?o by keeping its blocker ?b at
;;                      its start until ?o is placed ((deferred ?g ?b), ?b's count +1)
;;   (release ?g ?o ?b ...) bookkeeping: ?o is placed, so the deferred ?b may go (count -1)
;;
;; Learned knowledge is written into the PROBLEM only (this domain never changes):
;;   * one blocker b (placing o failed because b was already placed):  (after b o)
;;     and b's waiting count +1 -- exact, because placements are never undone;
;;   * several blockers B (failed once all of B were placed): a fresh nogood object g with
;;     (nogood-for g o), (nogood-blocker g b) for b in B, (nogood-open g), o's waiting count +1;
;;     the planner must (defer g o b) for some b in B that is still at its start -- exact;
;;   * no blocker (infeasible in every context): a nogood with no blocker, which can never be
;;     resolved, so o can never be placed and a goal that needs o becomes unsolvable.
(define (domain tool)
  (:requirements :strips :typing)
  (:types tool count nogood)
  (:constants c0 - count)
  (:predicates
    (at-work ?t - tool)
    (at-start ?x - tool)
    (placed ?x - tool)
    (after ?x - tool ?y - tool)
    (waiting ?x - tool ?n - count)
    (next ?n - count ?m - count)
    (nogood-for ?g - nogood ?o - tool)
    (nogood-blocker ?g - nogood ?b - tool)
    (nogood-open ?g - nogood)
    (deferred ?g - nogood ?b - tool))

  (:action move-to-work
    :parameters (?t - tool)
    :precondition (and (at-start ?t) (waiting ?t c0))
    :effect (and (not (at-start ?t)) (at-work ?t) (placed ?t)))

  (:action satisfy
    :parameters (?x - tool ?y - tool ?n - count ?m - count)
    :precondition (and (after ?x ?y) (placed ?y) (waiting ?x ?m) (next ?n ?m))
    :effect (and (not (after ?x ?y)) (not (waiting ?x ?m)) (waiting ?x ?n)))

  (:action defer
    :parameters (?g - nogood ?o - tool ?b - tool ?n - count ?m - count ?k - count ?l - count)
    :precondition (and (nogood-for ?g ?o) (nogood-blocker ?g ?b) (nogood-open ?g)
                       (at-start ?b) (waiting ?o ?m) (next ?n ?m) (waiting ?b ?k) (next ?k ?l))
    :effect (and (not (nogood-open ?g)) (deferred ?g ?b)
                 (not (waiting ?o ?m)) (waiting ?o ?n)
                 (not (waiting ?b ?k)) (waiting ?b ?l)))

  (:action release
    :parameters (?g - nogood ?o - tool ?b - tool ?n - count ?m - count)
    :precondition (and (deferred ?g ?b) (nogood-for ?g ?o) (placed ?o) (waiting ?b ?m) (next ?n ?m))
    :effect (and (not (deferred ?g ?b)) (not (waiting ?b ?m)) (waiting ?b ?n)))
)

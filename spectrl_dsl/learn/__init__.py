"""The GenRL backend: ARS, edge policies, kappa-polynomials, best paths, guards, and the methods.

Modules (docs/algorithm.md describes the algorithm as implemented):

* ``policy``: edge-policy MLP as a flat parameter vector, batched forward, observation normaliser
* ``ars``: Augmented Random Search over a batched objective
* ``kappa``: kappa-polynomial templates, batched unrolling, softmin
* ``paths``: P(u, i), bestIn(u, i), best paths, Algorithm 2's datasets (numpy/networkx only)
* ``guards``: decision-tree guards as plain data
* ``training``: what training is made of and reports (``EdgeResult``, ``Training``, ...)
* ``genrl``: Algorithm 1, the one loop every method runs (``train``)
* ``methods``: the methods as plug-ins (one module each) and their registry

Nothing is imported here, so ``spectrl_dsl.learn.paths`` works without torch, and
``spectrl_dsl.learn.methods`` lists the methods without importing any.
"""

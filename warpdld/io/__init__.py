"""Output: the HDF5 file of a run (:mod:`.h5`), atomic checkpoints (:mod:`.checkpoint`), USD export (:mod:`.usd`),
the XDMF sidecar (:mod:`.xdmf`) and the check that an output path can be written (:mod:`.paths`).

``warpdld.io`` itself imports nothing heavy; import the submodule you need.
"""

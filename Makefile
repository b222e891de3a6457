# rodsim pipeline. `make help` lists the targets.
SHELL := /bin/bash
.DELETE_ON_ERROR:
.SECONDARY:
.DEFAULT_GOAL := help

VENV    := .venv
PY      := $(VENV)/bin/python
RODSIM  := $(VENV)/bin/rodsim
OUT     := outputs
APT_PACKAGES := libosmesa6 libsuitesparse-dev libopenblas0-pthread
EXTRAS  := fast,render,plot,progress,export,peers,dev
# `make demo` on its own installs what the demo uses (rendering, progress bars): its rod
# steps in numpy and needs no numba, CHOLMOD, MuJoCo or USD. Any other goal installs every
# extra (pip adds only what is missing). One stamp per set of extras.
ifeq ($(strip $(MAKECMDGOALS)),demo)
APT_PACKAGES := libosmesa6
EXTRAS  := render,progress
endif
comma   := ,
STAMP   := $(VENV)/.installed-$(subst $(comma),-,$(EXTRAS))

help: ## list the targets
	@grep -hE '^[a-zA-Z_%/.-]+:.*## ' $(MAKEFILE_LIST) | \
	  awk -F':.*## ' '{printf "  \033[1m%-12s\033[0m %s\n", $$1, $$2}'

# -- set-up ---------------------------------------------------------------------------------
setup: $(STAMP) ## create .venv and install rodsim with every extra (and Debian packages as root)

$(STAMP): pyproject.toml scripts/setup.sh
	bash scripts/setup.sh "$(VENV)" "$(EXTRAS)" "$(APT_PACKAGES)"
	@touch $@

# -- the pipeline, for any structure S and scenario C -------------------------------------------
# configs/structures/S.yaml            -> outputs/graphs/S.h5   (rodsim build)
#                                      -> outputs/modes/S.h5    (rodsim modes)
# configs/scenarios/S/C.yaml           -> outputs/runs/S/C.h5   (rodsim run)
#                                      -> outputs/videos/S/C.mp4 (rodsim render)
# A structure built from a mesh names it in MESH_S below.
MESH_blub_fish := configs/meshes/blub_fish.obj
MESH_cgal_dino := configs/meshes/cgal_dino.off
MESH_koala     := configs/meshes/koala_50k.obj
MESH_mohawk    := configs/meshes/hair/tressfx_ratboy_mohawk_v4.polyline.obj
MESH_paper_tree := $(OUT)/meshes/paper_tree.obj

$(OUT)/meshes/paper_tree.obj: pipelines/make_tree.py | $(STAMP)
	@mkdir -p $(@D)
	$(PY) $< -o $@

# Each stage's outputs depend on the code of that stage, so an edit reruns what it touches;
# a stage's code is whole folders, so a new module is picked up without editing this list.
py_in = $(wildcard $(addsuffix /*.py,$(1)))
CORE_SRC   := $(wildcard rodsim/config/*.py rodsim/storage/common.py rodsim/errors.py)
BUILD_SRC  := $(CORE_SRC) $(call py_in,rodsim/geometry) rodsim/storage/graph_file.py
MODES_SRC  := $(call py_in,rodsim/fem rodsim/modal) rodsim/storage/modes_file.py
RUN_SRC    := $(call py_in,rodsim/scene rodsim/methods $(wildcard rodsim/methods/*/)) \
                rodsim/simulate.py rodsim/rotations.py rodsim/storage/trajectory_file.py rodsim/storage/support_record.py
RENDER_SRC := $(wildcard rodsim/render/*.py rodsim/render/shaders/* rodsim/commands/render.py)

.SECONDEXPANSION:
$(OUT)/graphs/%.h5: configs/structures/%.yaml $$(MESH_$$*) $(BUILD_SRC) | $(STAMP)
	@mkdir -p $(@D)
	$(RODSIM) build $(MESH_$*) --config $< -o $@

$(OUT)/modes/%.h5: $(OUT)/graphs/%.h5 configs/structures/%.yaml $(MODES_SRC)
	@mkdir -p $(@D)
	$(RODSIM) modes $< --config $(word 2,$^) -o $@

# outputs/runs/S/C.h5: the structure S is the scenario's folder name.
structure = $(firstword $(subst /, ,$(1)))
$(OUT)/runs/%.h5: configs/scenarios/%.yaml $(OUT)/graphs/$$(call structure,$$*).h5 $(OUT)/modes/$$(call structure,$$*).h5 $(RUN_SRC)
	@mkdir -p $(@D)
	$(RODSIM) run $< --graph $(word 2,$^) --modes $(word 3,$^) -o $@

$(OUT)/videos/%.mp4: $(OUT)/runs/%.h5 $(OUT)/graphs/$$(call structure,$$*).h5 configs/scenarios/%.yaml $(RENDER_SRC)
	@mkdir -p $(@D) $(dir $(OUT)/frames/$*)
	$(RODSIM) render $< --graph $(word 2,$^) --config $(word 3,$^) -o $@ --frames-dir $(OUT)/frames/$*

# -- figures: the paper's five experiments (SPEC §2) -------------------------------------------
FIG  := $(OUT)/figures
RUNS := $(OUT)/runs
GRAPHS := $(OUT)/graphs
SCEN := configs/scenarios
# $(call RENDER_FIG,FIGURE,first run,graph,scenario,extra arguments: panels, ghosts)
RENDER_FIG = $(RODSIM) render $(2) --graph $(3) --config $(4) -o $@ --frames-dir $(FIG)/frames/$(1) $(5)
STILL = $(PY) pipelines/figure_still.py $(FIG)/frames/$(1) --time $(2) -o $(FIG)/$(1).png --small docs/$(1).png

FIGURES := $(addprefix $(FIG)/,fig2_gravity.mp4 fig3_helix.mp4 fig4_sections.mp4 \
             fig5_tree.mp4 fig6_blub_fish.mp4 fig6_cgal_dino.mp4 \
             fig2_gravity.md fig4_sections.md fig4_sections_small_load.md fig5_tree.md fig6_meshes.md)

figures: $(FIGURES) ## regenerate every figure: MP4s, stills and tables under outputs/figures, stills in docs/

$(FIG)/fig2_gravity.mp4: $(RUNS)/paper_rod/gravity_4.9.h5 $(RUNS)/paper_rod/gravity_9.8.h5 $(RUNS)/paper_rod/gravity_19.6.h5 $(GRAPHS)/paper_rod.h5 $(SCEN)/paper_rod/gravity_9.8.yaml $(RENDER_SRC)
	@mkdir -p $(@D) $(FIG)/frames docs
	$(call RENDER_FIG,fig2_gravity,$<,$(GRAPHS)/paper_rod.h5,$(SCEN)/paper_rod/gravity_9.8.yaml,--also $(word 2,$^) --also $(word 3,$^) --label "g = 4.9 m/s2" --label "g = 9.8 m/s2" --label "g = 19.6 m/s2" --size 960x360)
	$(call STILL,fig2_gravity,-1)

$(FIG)/ghost_helix.h5: $(SCEN)/paper_helix/swinging_sphere.yaml $(GRAPHS)/paper_helix.h5 pipelines/rigid_ghost.py
	@mkdir -p $(@D)
	$(PY) pipelines/rigid_ghost.py $< --graph $(word 2,$^) -o $@

$(FIG)/fig3_helix.mp4: $(RUNS)/paper_helix/swinging_sphere.h5 $(FIG)/ghost_helix.h5 $(GRAPHS)/paper_helix.h5 $(SCEN)/paper_helix/swinging_sphere.yaml $(RENDER_SRC)
	@mkdir -p $(@D) $(FIG)/frames docs
	$(call RENDER_FIG,fig3_helix,$<,$(word 3,$^),$(word 4,$^),--ghost $(word 2,$^))
	$(call STILL,fig3_helix,1.0)

$(FIG)/fig4_sections.mp4: $(RUNS)/paper_rod/sections_9.8.h5 $(RUNS)/paper_rod_square/sections_9.8.h5 $(RUNS)/paper_rod_h/sections_9.8.h5 $(GRAPHS)/paper_rod.h5 $(GRAPHS)/paper_rod_square.h5 $(GRAPHS)/paper_rod_h.h5 $(SCEN)/paper_rod/sections_9.8.yaml $(RENDER_SRC)
	@mkdir -p $(@D) $(FIG)/frames docs
	$(call RENDER_FIG,fig4_sections,$<,$(word 4,$^),$(word 7,$^),--also $(word 2,$^) --also-graph $(word 5,$^) --also $(word 3,$^) --also-graph $(word 6,$^) --label circle --label square --label "H section" --size 960x360)
	$(call STILL,fig4_sections,-1)

$(FIG)/fig5_tree.mp4: $(RUNS)/paper_tree/gravity_9.8.h5 $(GRAPHS)/paper_tree.h5 $(SCEN)/paper_tree/gravity_9.8.yaml $(RENDER_SRC)
	@mkdir -p $(@D) $(FIG)/frames docs
	$(call RENDER_FIG,fig5_tree,$<,$(word 2,$^),$(word 3,$^))
	$(call STILL,fig5_tree,-1)

$(FIG)/fig6_%.mp4: $(RUNS)/%/rocking.h5 $(GRAPHS)/%.h5 $(SCEN)/%/rocking.yaml $(RENDER_SRC)
	@mkdir -p $(@D) $(FIG)/frames docs
	$(call RENDER_FIG,fig6_$*,$<,$(word 2,$^),$(word 3,$^))
	$(call STILL,fig6_$*,2.5)

# tables: speed, settled tips, error against the elastica where the scene has one
TABLE = $(PY) pipelines/figure_table.py -o $@
row = $(1)=$(RUNS)/$(2).h5,$(GRAPHS)/$(firstword $(subst /, ,$(2))).h5,$(SCEN)/$(2).yaml
$(FIG)/fig2_gravity.md: $(RUNS)/paper_rod/gravity_4.9.h5 $(RUNS)/paper_rod/gravity_9.8.h5 $(RUNS)/paper_rod/gravity_19.6.h5 pipelines/figure_table.py
	@mkdir -p $(@D)
	$(TABLE) $(call row,g=4.9,paper_rod/gravity_4.9) $(call row,g=9.8,paper_rod/gravity_9.8) $(call row,g=19.6,paper_rod/gravity_19.6)
SECTIONS = $(foreach s,paper_rod paper_rod_square paper_rod_h,$(call row,$(s),$(s)/sections_$(1)))
$(FIG)/fig4_sections.md: $(foreach s,paper_rod paper_rod_square paper_rod_h,$(RUNS)/$(s)/sections_9.8.h5) pipelines/figure_table.py
	@mkdir -p $(@D)
	$(TABLE) --second-moments $(call SECTIONS,9.8)
$(FIG)/fig4_sections_small_load.md: $(foreach s,paper_rod paper_rod_square paper_rod_h,$(RUNS)/$(s)/sections_0.98.h5) pipelines/figure_table.py
	@mkdir -p $(@D)
	$(TABLE) --second-moments $(call SECTIONS,0.98)
$(FIG)/fig5_tree.md: $(RUNS)/paper_tree/gravity_9.8.h5 pipelines/figure_table.py
	@mkdir -p $(@D)
	$(TABLE) $(call row,lattice,paper_tree/gravity_9.8)
$(FIG)/fig6_meshes.md: $(RUNS)/blub_fish/rocking.h5 $(RUNS)/cgal_dino/rocking.h5 pipelines/figure_table.py
	@mkdir -p $(@D)
	$(TABLE) $(call row,blub_fish,blub_fish/rocking) $(call row,cgal_dino,cgal_dino/rocking)

# -- the main job -----------------------------------------------------------------------------
DEMO := paper_rod/gravity_9.8
demo: $(OUT)/videos/$(DEMO).mp4 ## build, compute modes, run and render the paper's rod; print a summary
	@$(PY) pipelines/demo_summary.py $(OUT)/runs/$(DEMO).h5 --graph $(OUT)/graphs/paper_rod.h5 \
	  --scenario configs/scenarios/$(DEMO).yaml --video $<

# -- checks -----------------------------------------------------------------------------------
test: $(STAMP) ## run the test suite
	$(PY) -m pytest -q

lint: $(STAMP) ## ruff
	$(VENV)/bin/ruff check rodsim tests pipelines

bench: $(STAMP) ## benchmarks: modes, steps, rendering (long; not part of the tests)
	$(PY) pipelines/bench_cli.py --out $(OUT)/bench/cli.json  # what a user runs: rodsim run, cold and warm
	$(PY) pipelines/bench_modes.py
	$(PY) pipelines/bench_run.py --out $(OUT)/bench/run.json
	$(PY) pipelines/bench_chain.py --out $(OUT)/bench/chain.json  # modal_chain vs modal_warping
	$(PY) pipelines/bench_step.py --out $(OUT)/bench  # step parts vs floor, precompute (CSV, PNG)
	$(PY) pipelines/bench_scale.py --out $(OUT)/bench/scale  # koala and mohawk through the CLI
	$(PY) pipelines/bench_export.py -o $(OUT)/bench_export
	$(PY) pipelines/bench_peers.py --output $(OUT)/bench/peers.csv  # rows need the peers extra
	$(PY) pipelines/bench_render.py --out $(OUT)/bench/render
	$(PY) pipelines/bench_full.py --out $(OUT)/bench/full  # nonlinear_full: lattice, cgal_dino, blub_fish vs targets
	$(PY) pipelines/reference_convergence.py --json $(OUT)/bench/reference_convergence.json

# -- report: error against run time, and stability (issue 7) ---------------------------------
# `make -j2 report`: pipelines/report_sweep.py writes every case (outputs/report/cases/*.yaml,
# structures/*.yaml) and cases.mk; make includes that list and runs each case as a real
# `rodsim build / modes / run` chain (+ `rodsim compare`), in parallel. A run that fails is
# recorded (runs/CASE.rc holds its exit code, runs/CASE.log its messages), not fatal.
REPORT      := $(OUT)/report
REPORT_SRC  := $(wildcard pipelines/report_common.py pipelines/report_sweep.py \
                 pipelines/report_stability.py)
# Everything a run may execute (new method modules included), not the comparison code.
REPORT_RUN_SRC := $(filter-out rodsim/compare.py,$(wildcard rodsim/*.py rodsim/config/*.py \
                 rodsim/storage/*.py rodsim/commands/run.py)) $(RUN_SRC) $(MODES_SRC) $(BUILD_SRC)
COMPARE_SRC := $(wildcard rodsim/compare.py rodsim/commands/compare.py rodsim/reference/*.py)
RUN_TIMEOUT := 300

ifneq ($(filter report $(REPORT)/%,$(MAKECMDGOALS)),)
-include $(REPORT)/cases.mk
endif

$(REPORT)/cases.mk: $(REPORT_SRC) rodsim/config/scenario.py \
    configs/scenarios/paper_helix/rotating_sphere.yaml configs/structures/paper_helix.yaml | $(STAMP)
	@mkdir -p $(@D)
	$(PY) pipelines/report_sweep.py cases --out $(REPORT)
	@touch $@

$(REPORT)/graphs/%.h5: $(REPORT)/structures/%.yaml $$(RMESH_$$*) $(BUILD_SRC)
	@mkdir -p $(@D)
	@$(RODSIM) build $(RMESH_$*) --config $< -o $@ > $(@:.h5=.log) 2>&1 || echo "report: build $* failed (see $(@:.h5=.log))"

$(REPORT)/modes/%.h5: $(REPORT)/graphs/%.h5 $(REPORT)/structures/%.yaml $(MODES_SRC)
	@mkdir -p $(@D)
	@$(RODSIM) modes $< --config $(word 2,$^) -o $@ > $(@:.h5=.log) 2>&1 || echo "report: modes $* failed (see $(@:.h5=.log))"

# Before any timed run: fill the numba cache with every kernel variant (some compile on
# their first use inside the stepping loop, which would count as wall time).
$(REPORT)/warm.stamp: $(REPORT)/cases.mk $(REPORT_RUN_SRC) \
    $(foreach c,$(REPORT_WARM_RUNS),$(REPORT)/graphs/$(STRUCT_$(c)).h5 $(REPORT)/modes/$(STRUCT_$(c)).h5)
	@mkdir -p $(REPORT)/warm
	@for c in $(REPORT_WARM_RUNS); do s=$$(grep "^STRUCT_$$c " $(REPORT)/cases.mk | cut -d' ' -f3); \
	  $(RODSIM) run $(REPORT)/cases/$$c.yaml --graph $(REPORT)/graphs/$$s.h5 \
	  --modes $(REPORT)/modes/$$s.h5 -o $(REPORT)/warm/$$c.h5 > $(REPORT)/warm/$$c.log 2>&1 || true; done
	@touch $@

$(REPORT)/runs/%.rc: $(REPORT)/cases/%.yaml $(REPORT)/graphs/$$(STRUCT_$$*).h5 \
    $(REPORT)/modes/$$(STRUCT_$$*).h5 $(REPORT_RUN_SRC) | $(REPORT)/warm.stamp
	@mkdir -p $(@D)
	@rm -f $(@:.rc=.h5); timeout $(or $(TIMEOUT_$*),$(RUN_TIMEOUT)) $(RODSIM) run $< --graph $(word 2,$^) \
	  --modes $(word 3,$^) -o $(@:.rc=.h5) > $(@:.rc=.log) 2>&1; rc=$$?; echo $$rc > $@; \
	  [ $$rc = 0 ] || echo "report: run $* exited $$rc (see $(@:.rc=.log))"

$(REPORT)/references/%.h5: $(REPORT)/cases/$$(REFCASE_$$*).yaml \
    $(REPORT)/structures/$$(STRUCT_$$(REFCASE_$$*)).yaml pipelines/report_reference.py \
    pipelines/report_common.py rodsim/reference/dynamic.py
	@mkdir -p $(@D)
	$(PY) pipelines/report_reference.py --scenario $< --structure $(word 2,$^) -o $@ $(REFARGS_$*)

$(REPORT)/compare/%.json: $(REPORT)/runs/$$(RUN_$$*).rc $$(REFDEP_$$*) $(COMPARE_SRC)
	@mkdir -p $(@D)
	@run=$(REPORT)/runs/$(RUN_$*); if [ -f $$run.h5 ]; then $(RODSIM) compare $$run.h5 \
	  --reference $(REF_$*) --graph $(REPORT)/graphs/$(STRUCT_$(RUN_$*)).h5 \
	  --config $(REPORT)/cases/$(RUN_$*).yaml --json $@ > $(@:.json=.log) 2>&1 \
	  || echo '{"compare_failed": true}' > $@; else echo '{"run_failed": true}' > $@; fi

$(REPORT)/error_vs_runtime.csv: $(patsubst %,$(REPORT)/compare/%.json,$(REPORT_COMPARES)) \
    $(REPORT)/cases.mk
	$(PY) pipelines/report_sweep.py collect --out $(REPORT)

$(REPORT)/stability.csv: $(patsubst %,$(REPORT)/runs/%.rc,$(REPORT_STABILITY_RUNS)) \
    $(REPORT)/cases.mk rodsim/compare.py
	$(PY) pipelines/report_stability.py evaluate --out $(REPORT)

$(REPORT)/figures.txt: $(REPORT)/error_vs_runtime.csv $(REPORT)/stability.csv \
    pipelines/report_plots.py
	$(PY) pipelines/report_plots.py --out $(REPORT)

$(REPORT)/report.md: $(REPORT)/figures.txt pipelines/report_write.py
	$(PY) pipelines/report_write.py --out $(REPORT)

report: $(REPORT)/report.md ## error vs run time and stability sweeps -> outputs/report/report.md (use make -j2)

full-statics: $(STAMP) ## the fig. 6 meshes under their own weight, by nonlinear_full's static path (~15 min)
	$(PY) pipelines/full_statics.py --out $(OUT)/full_statics --docs docs

clean: ## remove generated outputs (keeps .venv)
	rm -rf $(OUT)

.PHONY: help setup demo test lint bench clean figures report full-statics

# Set-up and the two jobs. Everything goes through the venv at .venv/.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup demo test clean

$(STAMP): requirements.txt constraints.txt ros2_pkgs/agrefine/setup.py sim/setup.py ros2_pkgs/agrefine_ros/setup.py
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet -r requirements.txt -c constraints.txt
	$(BIN)/pip install --quiet --no-deps -e ros2_pkgs/agrefine -e sim -e ros2_pkgs/agrefine_ros
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(BIN)/agrefine demo

test: $(STAMP)
	$(BIN)/python -m pytest -q tests

clean:
	rm -rf $(VENV) runs build

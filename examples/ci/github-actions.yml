# .github/workflows/balbot.yml - refuse a pull request whose gain change makes the robot worse.
#
# Copy into your firmware repository. It expects balbot.toml at the repository root;
# adjust BALBOT_CONFIG otherwise. The check compares the pull request's config with
# the same file on the target branch (regression limits of [requirements.regression]),
# writes JUnit XML for the test panel, posts the Markdown summary to the job summary and
# as a pull-request comment, and uploads the HTML report as an artifact. A first step
# checks that the controller compiled into the firmware (`balbot export c`, in
# BALBOT_FIRMWARE_DIR) is what the reviewed config generates; it needs a [firmware] table.
name: balbot check

# No `paths:` filter on purpose: the gate must run whenever anything it reads changes,
# and that is more than balbot.toml (the waypoint CSVs and logs the config names, the
# exported controller in BALBOT_FIRMWARE_DIR). A filter that misses one of them lets a
# pull request that edits only a CSV merge unchecked. The check takes seconds.
on:
  pull_request:
  push:
    branches: [main]

permissions:
  contents: read
  pull-requests: write   # for the summary comment

env:
  BALBOT_CONFIG: balbot.toml
  BALBOT_FIRMWARE_DIR: firmware/balbot   # where balbot_controller.h/.c are committed

jobs:
  check:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
        with:
          fetch-depth: 0            # the baseline revision must be in the clone

      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"

      - name: Install balbot
        run: pip install "balbot @ git+https://github.com/your-org/balbot.git"   # or: pip install balbot

      - name: The firmware's controller is the reviewed config's
        run: balbot export c --config "$BALBOT_CONFIG" --out "$BALBOT_FIRMWARE_DIR" --float float --check

      - name: Check the gains
        id: check
        run: |
          set +e
          if [ "${{ github.event_name }}" = "pull_request" ]; then
            BASE="--baseline-ref origin/${{ github.base_ref }}"
          fi
          balbot check --config "$BALBOT_CONFIG" $BASE \
            --junit balbot-junit.xml --summary balbot-summary.md --report balbot-report.html
          echo "rc=$?" >> "$GITHUB_OUTPUT"
          cat balbot-summary.md >> "$GITHUB_STEP_SUMMARY"

      - name: Upload the report
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: balbot-report
          path: |
            balbot-report.html
            balbot-junit.xml

      - name: Publish the JUnit results
        if: always()
        uses: mikepenz/action-junit-report@v4
        with:
          report_paths: balbot-junit.xml

      - name: Comment on the pull request
        if: always() && github.event_name == 'pull_request'
        env:
          GH_TOKEN: ${{ github.token }}
        run: gh pr comment ${{ github.event.pull_request.number }} --body-file balbot-summary.md --edit-last || gh pr comment ${{ github.event.pull_request.number }} --body-file balbot-summary.md

      - name: Verdict
        run: exit ${{ steps.check.outputs.rc }}   # 0 pass, 1 a requirement failed, 2 config error, 3 numerical failure

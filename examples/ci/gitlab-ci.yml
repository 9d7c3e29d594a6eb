# .gitlab-ci.yml job - refuse a merge request whose gain change makes the robot worse.
#
# Include in your firmware repository's .gitlab-ci.yml. It expects balbot.toml at the
# repository root. On a merge request the config is compared with the target branch;
# the JUnit XML shows in the merge request's test report, the HTML report is kept as an
# artifact, and the Markdown summary is posted as a merge-request note when the
# BALBOT_NOTE_TOKEN variable (a project access token with api scope) is set. The first
# step checks that the controller compiled into the firmware (`balbot export c`, in
# BALBOT_FIRMWARE_DIR) is what the reviewed config generates; it needs a [firmware] table.
balbot-check:
  image: python:3.11
  variables:
    BALBOT_CONFIG: balbot.toml
    BALBOT_FIRMWARE_DIR: firmware/balbot   # where balbot_controller.h/.c are committed
    GIT_DEPTH: 0                      # the baseline revision must be in the clone
  # No `changes:` filter on purpose: the gate reads more than balbot.toml (the waypoint
  # CSVs and logs the config names, the exported controller); a filter that misses one
  # lets a merge request that edits only a CSV through unchecked. The check takes seconds.
  rules:
    - if: $CI_PIPELINE_SOURCE == "merge_request_event"
    - if: $CI_COMMIT_BRANCH == $CI_DEFAULT_BRANCH
  script:
    - pip install balbot               # or: pip install "balbot @ git+https://your.gitlab/your-group/balbot.git"
    - balbot export c --config "$BALBOT_CONFIG" --out "$BALBOT_FIRMWARE_DIR" --float float --check
    - |
      BASE=""
      if [ -n "$CI_MERGE_REQUEST_TARGET_BRANCH_NAME" ]; then
        git fetch origin "$CI_MERGE_REQUEST_TARGET_BRANCH_NAME"
        BASE="--baseline-ref origin/$CI_MERGE_REQUEST_TARGET_BRANCH_NAME"
      fi
      set +e
      balbot check --config "$BALBOT_CONFIG" $BASE \
        --junit balbot-junit.xml --summary balbot-summary.md --report balbot-report.html
      rc=$?
      set -e
      if [ -n "$CI_MERGE_REQUEST_IID" ] && [ -n "$BALBOT_NOTE_TOKEN" ]; then
        python3 -c 'import json,sys; print(json.dumps({"body": open("balbot-summary.md").read()}))' > note.json
        curl --silent --show-error --fail --request POST \
          --header "PRIVATE-TOKEN: $BALBOT_NOTE_TOKEN" --header "Content-Type: application/json" \
          --data @note.json \
          "$CI_API_V4_URL/projects/$CI_PROJECT_ID/merge_requests/$CI_MERGE_REQUEST_IID/notes" > /dev/null
      fi
      exit $rc                        # 0 pass, 1 a requirement failed, 2 config error, 3 numerical failure
  artifacts:
    when: always
    paths: [balbot-report.html, balbot-summary.md]
    reports:
      junit: balbot-junit.xml

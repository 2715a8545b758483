# The post-experiment questionnaire of `usarteam study` (paper section 5.4, Table 4).
# A 5-point Likert scale: 5 = strongly agree ... 1 = strongly disagree.
# Each statement is asked once per control mode the participant used ("{mode}" is replaced by
# the mode's name: "semi-autonomous" or "teleoperation"). Edit freely; ids must be unique.
# Pass your own file with `usarteam study --questionnaire FILE`.
scale:
  min: 1
  max: 5
  labels: ["strongly disagree", "disagree", "neutral", "agree", "strongly agree"]
items:
  - id: overall_experience
    text: "Overall, I had a good experience using the {mode} mode."
  - id: felt_stressed
    text: "I felt stressed during the mission in the {mode} mode."
  - id: easy_to_control
    text: "It was easy to control the robots in the {mode} mode."
  - id: aware_of_robots
    text: "I knew what each robot was doing at all times in the {mode} mode."
  - id: could_handle_more
    text: "I could have handled more robots in the {mode} mode."
  - id: found_victims
    text: "I was confident that the team found the victims in the {mode} mode."
  - id: interface_clear
    text: "The interface (camera, map and team views) was clear in the {mode} mode."
  - id: would_use_again
    text: "I would use the {mode} mode again in a real rescue mission."

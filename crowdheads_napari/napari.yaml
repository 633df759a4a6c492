name: crowdheads
display_name: crowdheads
contributions:
  commands: []
